"""Wire protocols, defined once and shared by runtime/ and firmware_sim/: the project's CAN frames
(``imuedge.dbc``, through cantools), SAE J1939 inertial PGNs, and MAVLink 2 (through pymavlink)."""
