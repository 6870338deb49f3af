# SPDX-License-Identifier: BSD-3-Clause
"""The hand: principal motion directions (PMDs) fitted from glove data, and the finger samplers."""
