"""The real bench on CAN: the EPOS2 driver (CANopen), its PDO map and bus budget, bring-up, the sensors' scaling and the hardware station."""
