"""The emulated bench: EPOS2 drives built from the EDS (``drive``), the unit they move (``plant``), the
faults it can be made to show (``faults``) and the CAN peer that ties them together (``bench``). It sits
above ``hardware/``: the hardware station is handed its bus, and never imports it."""
