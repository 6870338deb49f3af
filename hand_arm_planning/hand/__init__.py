"""The hand: principal motion directions (PMDs) fitted from glove data, and the finger samplers."""
