"""Ablations: how precise must a reference be (root-position noise), and what the contact reward buys."""
