//! Training targets of the critic and the actor: eqs. (2)–(3) for demonstrations and eqs.
//! (4), (5) and (11) for reinforcement learning. Plain functions over slices.

/// Eqs. (2)–(3): state values along a demonstration that reached the goal at its last record
/// T: V(s_T) = 0 and V(s_{t−1}) = γ V(s_t) + r_t. `rewards[t]` is r_t, the reward of record t;
/// `out[t]` receives V(s_t).
pub fn demo_values(rewards: &[f32], gamma: f32, out: &mut [f32]) {
    assert_eq!(rewards.len(), out.len());
    let n = out.len();
    if n == 0 {
        return;
    }
    out[n - 1] = 0.0;
    for t in (1..n).rev() {
        out[t - 1] = gamma * out[t] + rewards[t];
    }
}

/// How an RL step ended, for the TD target of eq. (4).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StepEnd {
    /// The episode goes on: bootstrap from V(s_{t+1}).
    Continue,
    /// s_{t+1} is the goal (r ≥ r_goal): a true terminal, V(s_{t+1}) = 0 as in eq. (2).
    Goal,
    /// t_max was reached at s_{t+1}: r_fail is added to r_{t+1}, and the failure is treated as
    /// terminal (V(s_{t+1}) = 0) so that r_fail acts as the penalty the paper intends; see
    /// the README ("terminated and truncated").
    TimeLimit,
    /// The physics aborted the episode: no target is learned from this step.
    Aborted,
}

/// Eq. (4): TD_error = r_{t+1} + γ V(s_{t+1}) − V(s_t), with V(s_{t+1}) = 0 past a terminal.
pub fn td_error(r_next: f32, gamma: f32, v_next: f32, v: f32, end: StepEnd) -> f32 {
    let bootstrap = match end {
        StepEnd::Continue => v_next,
        StepEnd::Goal | StepEnd::TimeLimit | StepEnd::Aborted => 0.0,
    };
    r_next + gamma * bootstrap - v
}

/// TD(λ) in place: turns the one-step errors of eq. (4) along one episode, `td[t]` for the
/// transition s_t → s_{t+1}, into δ^λ_t = Σ_k (γλ)^k TD_error_{t+k}, summed to the episode's
/// end (the last transition is terminal, so nothing is bootstrapped past it). λ = 0 leaves eq.
/// (4) unchanged; λ = 1 gives G_t − V(s_t), the discounted return minus the critic's value.
/// Not in the paper: eq. (4) moves the goal's large TD error back by one step per episode, so
/// a correction needed early in an episode is credited only after as many goal episodes as it
/// is steps before the goal.
pub fn lambda_errors(td: &mut [f32], gamma: f32, lambda: f32) {
    if lambda == 0.0 {
        return;
    }
    for t in (0..td.len().saturating_sub(1)).rev() {
        td[t] += gamma * lambda * td[t + 1];
    }
}

/// Eq. (5): T_c(s_t) = V(s_t) + β · TD_error.
pub fn critic_target(v: f32, beta: f32, td: f32) -> f32 {
    v + beta * td
}

/// Eq. (11): T_a(s_t) = a(s_t) + ρ · TD_error · (a'(s_t) − a(s_t)), per action component.
pub fn actor_target(a: &[f32], a_taken: &[f32], rho: f32, td: f32, out: &mut [f32]) {
    for ((o, &m), &t) in out.iter_mut().zip(a).zip(a_taken) {
        *o = m + rho * td * (t - m);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lambda_errors_sum_the_discounted_tail() {
        // γ = 0.5, λ = 0.5: γλ = 0.25. δ = [1, 2, 4] → [1 + 0.25·(2 + 0.25·4), 2 + 0.25·4, 4].
        let mut td = [1.0, 2.0, 4.0];
        lambda_errors(&mut td, 0.5, 0.5);
        assert_eq!(td, [1.75, 3.0, 4.0]);
        let mut td = [1.0, 2.0, 4.0];
        lambda_errors(&mut td, 0.5, 0.0);
        assert_eq!(td, [1.0, 2.0, 4.0], "λ = 0 is eq. (4)");
        // λ = 1: the return minus the value. γ = 0.5, r = [−1, −1, −4] after V = [0, 0, 0],
        // terminal after the third: TD = r, and δ^λ_t = G_t − V(s_t) with
        // G = [−1 − 0.5 − 0.25·4, −1 − 0.5·4, −4] = [−2.5, −3, −4].
        let mut td = [-1.0, -1.0, -4.0];
        lambda_errors(&mut td, 0.5, 1.0);
        assert_eq!(td, [-2.5, -3.0, -4.0]);
    }

    #[test]
    fn demo_values_match_a_hand_worked_three_step_case() {
        // Records 0, 1, 2 (goal at T = 2), γ = 0.5, rewards r_0 = −9 (unused), r_1 = −2, r_2 = −1.
        // Eq. 2: V(s_2) = 0. Eq. 3: V(s_1) = γ·V(s_2) + r_2 = −1; V(s_0) = γ·V(s_1) + r_1 = −0.5 − 2 = −2.5.
        let mut v = [9.0; 3];
        demo_values(&[-9.0, -2.0, -1.0], 0.5, &mut v);
        assert_eq!(v, [-2.5, -1.0, 0.0]);
    }

    #[test]
    fn td_error_and_targets_match_hand_worked_numbers() {
        // r = −0.2, γ = 0.9, V(s') = −1, V(s) = −1.5: TD = −0.2 − 0.9 + 1.5 = 0.4.
        let td = td_error(-0.2, 0.9, -1.0, -1.5, StepEnd::Continue);
        assert!((td - 0.4).abs() < 1e-6);
        // Terminal: no bootstrap. TD = −0.2 + 1.5 = 1.3 for a goal and for the time limit.
        assert!((td_error(-0.2, 0.9, -1.0, -1.5, StepEnd::Goal) - 1.3).abs() < 1e-6);
        assert!((td_error(-0.2, 0.9, -1.0, -1.5, StepEnd::TimeLimit) - 1.3).abs() < 1e-6);
        // Eq. 5 with β = 0.1: T_c = −1.5 + 0.04 = −1.46.
        assert!((critic_target(-1.5, 0.1, td) - -1.46).abs() < 1e-6);
        // Eq. 11 with ρ = 0.5: a = [0.2, −0.4], a' = [0.7, −0.4] → T_a = [0.2 + 0.5·0.4·0.5, −0.4] = [0.3, −0.4].
        let mut out = [0.0; 2];
        actor_target(&[0.2, -0.4], &[0.7, -0.4], 0.5, td, &mut out);
        assert!((out[0] - 0.3).abs() < 1e-6 && (out[1] - -0.4).abs() < 1e-6);
    }
}
