"""The robot and its protocol: Rollo's constants and wheel-speed model (``model``), the 3-byte
datagram (``protocol``), the keyboard's state machine (``keymap``), other programs' velocity
commands (``command``), the driver loop and its watchdog (``driver``), the stop on every way
out (``safety``), the closed-loop steering (``steering``) and the square test (``square``)."""
