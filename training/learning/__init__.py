"""What learns: the policy, the PPO subclass that plays curriculum rounds, the curricula.

* :mod:`~training.learning.policy` — ``MCDropoutPolicy``, the actor-critic with MC dropout;
* :mod:`~training.learning.curriculum_ppo` — ``CurriculumPPO`` (SB3's PPO whose rollouts are
  rounds of one episode per environment) and its ``RoundDriver``;
* :mod:`~training.learning.curricula` — the five curricula behind one level sampler;
* :mod:`~training.learning.plr` — the Prioritised Level Replay buffer and scores;
* :mod:`~training.learning.ascent` — ActiveRL's gradient ascent of the critic's uncertainty;
* :mod:`~training.learning.round_callbacks` — the round events the algorithm fires (``RoundCallback``).
"""
