"""Controller library and node (thesis Ch. 3-7, DESIGN §7)."""
