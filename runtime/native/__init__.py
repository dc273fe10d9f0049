"""The per-sample path around the model step compiled in C (``sample_path.c``), loaded with ctypes; the pure-Python
path stays the reference and the fallback (``sample_path`` in the runtime config)."""
