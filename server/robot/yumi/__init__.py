"""ABB YuMi (IRB 14000): kinematics now; RWS, EGM and the RAPID command server arrive with the hardware drivers."""
