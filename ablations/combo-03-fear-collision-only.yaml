# Combo 3: Fear from the imagined collision risk only.
beta: 1.0
