"""etcnet agent: one process = one agent core + a Zenoh session + a real-time clock."""
