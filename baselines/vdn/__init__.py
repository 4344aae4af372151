"""The reference Vector Detection Network (Dong et al., IEEE TAI 2021; DESIGN §9)."""
