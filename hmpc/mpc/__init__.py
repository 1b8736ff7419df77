"""The hybrid MPC of the paper: CD-MPC (long horizon, key frames) and WB-MPC (20 ms steps)."""
