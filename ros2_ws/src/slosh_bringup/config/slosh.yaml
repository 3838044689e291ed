# Parameters of the slosh nodes, overriding their defaults. Empty for now.
/**:
  ros__parameters: {}
