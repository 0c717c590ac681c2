"""The model layer, below the controllers, the stations and the analysis.

- ``thesis``: the thesis's numbers, stated once, in its own units;
- ``units``: the conversions from them to SI;
- ``gains``: the impedance gain sets (``ImpedanceGains``, ``PRESETS``);
- ``loops``: the thesis's transfer functions (Pn, W2, Q, C(s)), Routh-Hurwitz and the gain checks.
"""
