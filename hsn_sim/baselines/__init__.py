"""The paper's baselines, retrained on our data: DeepSyn and QuaterNet (short range), HP-GAN and MT-VAE (long range)."""
