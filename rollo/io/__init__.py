"""The network, the terminal and the files: the robot's UDP link (``link``), raw keyboard input
(``terminal``), output that never holds a driving loop (``console``), rejected inputs told once a
second (``tally``), the wall and virtual clocks (``clock``), outputs written beside and renamed
(``files``), one writer per output (``claim``) and TOML files (``tomlfile``)."""
