"""Independent reference implementations the tests compare dhdyn against (share no dhdyn code)."""
