# Combo 2: Fear from the imagined state deviation only.
beta: 0.0
