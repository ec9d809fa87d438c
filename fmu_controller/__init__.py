"""Position controllers of the AGC cylinder and their FMUs: the paper's adaptive backstepping,
traditional backstepping and PID, all with the ports of INTERFACE.md."""
