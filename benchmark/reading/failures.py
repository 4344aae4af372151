"""Why a labelled pointer could not be read: the reasons of the `failure` column of readings.csv."""

# Failure reasons, one per row of readings.csv where no value could be read.
OUT_OF_RANGE = "out_of_range"          # the ray misses the scale of a full-circle dial
WRONG_DIAL = "wrong_dial"              # the pointer is read on another dial of the meter than its own
NO_POINTER = "no_pointer"              # the method found fewer pointers than the meter has
NO_TEMPLATE = "no_template"            # no template for the meter's type, or no template box assigned
FEW_KEYPOINTS = "few_keypoints"        # template or image patch has too few keypoints to match
FEW_MATCHES = "few_matches"            # too few matches survive the ratio test
NO_HOMOGRAPHY = "no_homography"        # RANSAC found no model with enough inliers
DEGENERATE_HOMOGRAPHY = "degenerate_homography"  # the model folds, flips or collapses the meter box
FAILURES = (OUT_OF_RANGE, WRONG_DIAL, NO_POINTER, NO_TEMPLATE, FEW_KEYPOINTS, FEW_MATCHES, NO_HOMOGRAPHY, DEGENERATE_HOMOGRAPHY)
