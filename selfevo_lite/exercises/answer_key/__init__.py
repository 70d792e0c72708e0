"""Answer keys of the open-ended exercises: the grader's own references for their automatically checked
numeric parts. They live on the instructor's side only: ``python -m selfevo_lite student-pack`` leaves
this folder out, ``python -m selfevo_lite autograder`` carries it, and while an exercise is graded the
sandbox disables every function here and refuses to read its source."""
