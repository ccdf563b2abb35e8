"""The bus: message types, codec, keys, Zenoh sessions, clocks, node runner (DESIGN §8)."""
