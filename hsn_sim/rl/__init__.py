"""Reinforcement learning: training and evaluating trackers with stable-baselines3."""
