"""The MuJoCo humanoid: model loading, inverse kinematics, reference trajectories."""
