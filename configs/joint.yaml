# The single joint-policy agent: one actor for all 14 joints on both agents' observations, one critic, team reward.
trainer: joint
