"""Control: the closed loop, safety filter, escape look-ahead, collision prediction."""
