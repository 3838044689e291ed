"""Orchestration of the slosh nodes: process handling and the pour script."""
