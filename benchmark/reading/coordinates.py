"""Points and boxes of the reading pipeline, in continuous image coordinates.

Pixel (i, j) covers [i, i+1) × [j, j+1); a box is (x, y, width, height) in such coordinates, and
homographies are 3 × 3 float64 matrices acting on such points.
"""

Point = tuple[float, float]
Box = tuple[float, float, float, float]
