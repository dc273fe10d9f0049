"""Classical orientation and position baselines: integration, Mahony, VQF, strapdown INS."""
