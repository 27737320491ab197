/*
 * supply.h - the pneumatic supply of the soft arm, no FMI: a pressure
 * regulator, a valve and a volume (docs/supply.md, "Model").
 *
 *   regulator  dp_reg/dt = (r - p_reg) / tau_reg,  r = clamp(p_set, p_atm, p_supply)
 *              (tau_reg = 0: p_reg = r; the regulator holds its outlet whatever the flow)
 *   valve      m_dot = clamp(G (p_reg - p), -m_dot_max, m_dot_max)
 *              (linearised orifice; the limit stands for choked flow)
 *   volume     dp/dt = (R T / V) m_dot,  V = V_bladder + V_hose (isothermal, rigid)
 *
 * With the set-point held over a step the right-hand side is linear in each
 * of the three flow regimes (venting at the limit, linear, filling at the
 * limit) and the step is solved in closed form, regime by regime; the
 * switching times are found by bisection on intervals where the flow is
 * monotone (supply.c).  No global mutable state.
 */
#ifndef SOFTARM_SUPPLY_H
#define SOFTARM_SUPPLY_H

typedef struct {
    double p_supply, p_atm, tau_reg, G, m_dot_max, V, R, T;
    /* derived by sup_prepare */
    double a;      /* 1 / tau_reg [1/s] (0 when tau_reg = 0: the regulator is ideal) */
    double k;      /* R T G / V [1/s]: rate of the linear orifice + volume */
    double s;      /* R T m_dot_max / V [Pa/s]: |dp/dt| at the flow limit */
    double dp_lim; /* m_dot_max / G [Pa]: |p_reg - p| above which the flow is limited */
} sup_config;

typedef struct {
    double p_reg, p;       /* states [Pa] */
    double m_dot;          /* flow into the volume at the end of the last step [kg/s] */
    double t_flow_limited; /* time the valve was at its flow limit since the start [s] */
    double t_supply_limited; /* time the set-point lay outside [p_atm, p_supply] [s] */
    int valve;             /* -1 venting at the limit, 0 linear, +1 filling at the limit (end of step) */
    int saturated;         /* last step: set-point clamped or flow limited */
    int segments;          /* regime segments of the last step (diagnostics) */
} sup_state;

/* Derived constants; the parameters must have been checked (all > 0 but tau_reg >= 0). */
void sup_prepare(sup_config *c);
/* Both pressures at p_start (which lies in [p_atm, p_supply]), counters zero. */
void sup_reset(const sup_config *c, sup_state *s, double p_start);
/* The flow through the valve for the two pressures [kg/s]. */
double sup_flow(const sup_config *c, double p_reg, double p);
/* Advance by h > 0 with the set-point p_set held (any finite value; clamped). */
void sup_step(const sup_config *c, sup_state *s, double p_set, double h);

#endif /* SOFTARM_SUPPLY_H */
