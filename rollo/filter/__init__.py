"""The extended Kalman filter on (x, y, θ), pure and on arrays.

``types`` (the vocabulary: config, result rows, statuses, events), ``model`` (the 2016 model:
control from wheel speeds, prediction, update), ``segment`` (the closed-form prediction between
two measurements), the timing policies ``seed`` (the 2016 loop, as it was) and ``ordered``
(rollo's), ``batch`` (the ordered policy compiled), ``live`` (measurements as they arrive),
``gate`` (the χ² gate), ``fit`` and ``params`` (odometry and noise fitted by ``rollo calibrate``).
"""
