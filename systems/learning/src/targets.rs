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
