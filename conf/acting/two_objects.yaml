# Opt-in, for the paper's world of at most two objects: acting=ours, and stop where two other objects
# are named and the answer is no (the reasoning table's two-object rule, built in). A scene with a
# third object breaks it: two others in view and the query hidden behind one, it answers no without
# looking. BENCHMARKS.md, "Acting"; Table V's count_stop row. Changes no training.
greedy_moves: move_or_stop  # how the move policy acts greedily: argmax | move_or_stop (stop unless both moves together are likelier)
stop_when_sure: 0.99  # stop where the predictor is surer of its answer than this (1.0: never)
stop_when_sure_from: 1  # that rule only from the view after this many moves on (0: every view)
stop_when_named: 1.9  # stop where more than this many other objects are named and the answer is no (perception.fusion=detect_tally only)
