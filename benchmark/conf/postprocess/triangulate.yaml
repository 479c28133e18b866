# Pairwise triangulation of the ensemble median: undistort, DLT per camera pair, median over pairs,
# reproject through each camera (the 3D step of the paper's triangulation loss). Needs calibration.
_target_: methods.postprocess.pairwise_triangulation
_partial_: true
