"""Methods scored by the suite: the reference VDN and the Hough baseline."""
