"""Linear algebra the layers above share: spectral radii, Fourier modes, symmetry."""
