# Combo 1 (Tables 1-2): Brain-SAD FULL. No change to the agent's defaults.
{}
