"""Initial guesses: where a solve without a warm start begins (a straight line, a global planner's path)."""
