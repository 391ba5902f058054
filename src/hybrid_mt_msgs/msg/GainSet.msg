# The 18 gains of the CCPM controller (Table 1) and our 6 Kp, each array ordered
# x, y, z, alpha, beta, gamma. Units: card command units per mm (x, y, z)
# or per rad (alpha, beta, gamma) of the error or increment they multiply.
float64[6] kc   # conventional tracking gains on the accumulated feeding error (Eq. 20-23)
float64[6] ke   # cross-coupling gains on the contour error
float64[6] kv   # speed pre-compensation gains on the reference increment
float64[6] kp   # proportional gains on the tracking error (departure from the paper; 0 = the paper's law)
