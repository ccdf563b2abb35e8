"""Eelume vehicle descriptions, Pinocchio model, kinematics and dynamics terms (thesis Ch. 2)."""
