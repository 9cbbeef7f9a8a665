# circle_left six times, then stop
name: exhaustive
