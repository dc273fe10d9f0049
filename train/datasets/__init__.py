"""Readers for external datasets (BROAD, TUM-VI, EuRoC/ASL) and resampling."""
