# The tracking task: a target trajectory l(t) per arm; episodes start on their trajectory.
env:
  task: track
reset:
  close_start_share: 0.0
safety_filter:
  in_loop: false              # not tuned with the safety filter in the loop
  weight: 0.0
