"""slosh_common: node plumbing shared by the slosh nodes (parameters, QoS, main loop)."""
