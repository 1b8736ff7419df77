# hmpc test composition (written for hmpc's tests): parts placed as the author's controller places
# its pseq_file entries. equal_time.pseq from 0 to 2.5 s; degrees.pseq twice as fast from 4 s (its
# own world poses); near_orthonormal.pseq from its t = 0.5 s, 0.5 s after that, where the dancer is.
name: composed
parts:
  - pseq/equal_time.pseq
  - file: pseq/degrees.pseq
    time_offset: 4.0
    play_speed: 2.0
  - filename: pseq/near_orthonormal.pseq
    initial_phase: 0.5
gap: 0.5
