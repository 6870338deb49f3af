# SPDX-License-Identifier: BSD-3-Clause
"""Planning pieces that know nothing about hands: roadmap, graph search, smoothing."""
