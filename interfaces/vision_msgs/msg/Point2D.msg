# A point in 2D image space (pixels).
float64 x
float64 y
