//! The live scope of `lathe-avc monitor` on a terminal (ratatui): per axis, rolling plots of the
//! displacement, the control force against its limit and the estimated cutting force; above
//! them the controller state and fault, and while the daemon's detector declares chatter
//! ([`FLAG_CHATTER`]) a banner naming the axis, the frequency and the severity (the episode's
//! samples are marked red along the top of the axis' displacement plot); below, the loop timing
//! and the telemetry losses.
//!
//! This module only draws: [`Scope`] holds a rolling window of samples plus a status the
//! monitor fills in, and [`Scope::draw`] renders one frame.

use lathe_telemetry::gaps::GapTracker;
use lathe_telemetry::sample::{
    AXIS_NAMES, FLAG_CHATTER, FLAG_FORCE_SATURATED, TELEMETRY_AXES, TelemetrySample, state_name,
};
use ratatui::Frame;
use ratatui::layout::{Constraint, Layout, Rect};
use ratatui::style::{Color, Modifier, Style};
use ratatui::symbols::Marker;
use ratatui::text::{Line, Span};
use ratatui::widgets::{Axis, Block, Chart, Dataset, GraphType, Paragraph};
use std::collections::VecDeque;

/// One trace of a chart: legend name, colour, (time ms, value) points.
type Trace<'a> = (&'a str, Color, Vec<(f64, f64)>);

/// Points drawn per trace at most (the window is decimated to this).
const MAX_POINTS: usize = 600;
/// Event lines kept for display.
const MAX_EVENT_LINES: usize = 4;

/// Connection status shown in the header.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct LinkStatus {
    /// Service name.
    pub service: String,
    /// Attached to the service.
    pub attached: bool,
    /// Publishers on the service.
    pub publishers: usize,
}

/// The scope's state: a rolling window of samples and the lines to show.
#[derive(Debug)]
pub struct Scope {
    window: VecDeque<TelemetrySample>,
    window_samples: usize,
    events: VecDeque<String>,
    /// Freeze the plots (samples are still counted and recorded).
    pub paused: bool,
    /// The link status.
    pub link: LinkStatus,
    /// Samples per second measured over the last second.
    pub rate_per_s: f64,
}

impl Scope {
    /// A scope showing the last `window_samples` samples.
    pub fn new(window_samples: usize, link: LinkStatus) -> Self {
        Self {
            window: VecDeque::with_capacity(window_samples),
            window_samples: window_samples.max(2),
            events: VecDeque::new(),
            paused: false,
            link,
            rate_per_s: 0.0,
        }
    }

    /// Adds a sample to the window (unless paused).
    pub fn push(&mut self, s: &TelemetrySample) {
        if self.paused {
            return;
        }
        if self.window.len() == self.window_samples {
            self.window.pop_front();
        }
        self.window.push_back(*s);
    }

    /// Clears the window (a publisher restart makes the old samples another time base).
    pub fn clear(&mut self) {
        self.window.clear();
    }

    /// Widens (`factor` > 1) or narrows the window.
    pub fn zoom(&mut self, factor: f64) {
        let n = (self.window_samples as f64 * factor).round() as usize;
        self.window_samples = n.clamp(100, 200_000);
        while self.window.len() > self.window_samples {
            self.window.pop_front();
        }
    }

    /// Adds a line to the event log.
    pub fn event(&mut self, line: String) {
        if self.events.len() == MAX_EVENT_LINES {
            self.events.pop_front();
        }
        self.events.push_back(line);
    }

    /// Draws one frame.
    pub fn draw(&self, frame: &mut Frame, gaps: &GapTracker) {
        let banner = self.window.back().and_then(chatter_banner);
        let [header, plots, footer] = Layout::vertical([
            Constraint::Length(3 + u16::from(banner.is_some())),
            Constraint::Min(9),
            Constraint::Length(4 + MAX_EVENT_LINES as u16),
        ])
        .areas(frame.area());
        frame.render_widget(self.header(banner), header);
        let columns =
            Layout::horizontal([Constraint::Ratio(1, TELEMETRY_AXES as u32); TELEMETRY_AXES])
                .split(plots);
        for (axis, area) in columns.iter().enumerate() {
            self.draw_axis(frame, *area, axis);
        }
        frame.render_widget(self.footer(gaps), footer);
    }

    fn header(&self, banner: Option<String>) -> Paragraph<'_> {
        let latest = self.window.back();
        let (state, fault) = latest.map_or(("-".to_string(), 0), |s| {
            (state_name(s.state), s.fault_code)
        });
        let fault_style = if fault != 0 {
            Style::default().fg(Color::Red).add_modifier(Modifier::BOLD)
        } else {
            Style::default().fg(Color::Green)
        };
        let link = match (self.link.attached, self.link.publishers) {
            (false, _) => "waiting for the service".to_string(),
            (true, 0) => "attached, no publisher (daemon stopped?)".to_string(),
            (true, n) => format!("attached, {n} publisher"),
        };
        let line = Line::from(vec![
            Span::raw(format!("{}  |  ", self.link.service)),
            Span::styled(
                format!("state {state}"),
                Style::default().add_modifier(Modifier::BOLD),
            ),
            Span::raw("  "),
            Span::styled(fault_text(fault), fault_style),
            Span::raw(format!(
                "  |  {link}  |  {:.0} samples/s{}  |  q quit, p pause, +/- window",
                self.rate_per_s,
                if self.paused { "  PAUSED" } else { "" }
            )),
        ]);
        let mut lines = vec![line];
        if let Some(banner) = banner {
            lines.push(Line::from(Span::styled(
                banner,
                Style::default()
                    .fg(Color::Black)
                    .bg(Color::Red)
                    .add_modifier(Modifier::BOLD),
            )));
        }
        Paragraph::new(lines).block(Block::bordered().title(" lathe-avc monitor "))
    }

    fn footer(&self, gaps: &GapTracker) -> Paragraph<'_> {
        let mut lines = vec![self.timing_line(), loss_line(gaps)];
        lines.extend(self.events.iter().map(|e| Line::from(e.clone())));
        Paragraph::new(lines).block(Block::bordered().title(" loop timing, losses, events "))
    }

    fn timing_line(&self) -> Line<'_> {
        let Some(latest) = self.window.back() else {
            return Line::from("no samples yet");
        };
        let max_wake = self
            .window
            .iter()
            .map(|s| s.wake_latency_ns)
            .max()
            .unwrap_or(0);
        let max_compute = self.window.iter().map(|s| s.compute_ns).max().unwrap_or(0);
        Line::from(format!(
            "loop {:.0} Hz  wake latency {:.1} µs (max {:.1})  compute {:.1} µs (max {:.1})  missed deadlines {}  cycle {}",
            latest.loop_rate_hz,
            f64::from(latest.wake_latency_ns) / 1e3,
            f64::from(max_wake) / 1e3,
            f64::from(latest.compute_ns) / 1e3,
            f64::from(max_compute) / 1e3,
            latest.missed_deadlines,
            latest.cycle
        ))
    }

    fn draw_axis(&self, frame: &mut Frame, area: Rect, axis: usize) {
        let [disp, force, cutting] = Layout::vertical([Constraint::Ratio(1, 3); 3]).areas(area);
        let name = AXIS_NAMES[axis];
        let t = self.times_ms();
        let measured = self.series(&t, |s| s.axes[axis].measured_m * 1e6);
        let estimated = self.series(&t, |s| s.axes[axis].states[0] * 1e6);
        let displacement = [
            ("probe", Color::Cyan, measured),
            ("estimate", Color::Yellow, estimated),
        ];
        let marks = self.chatter_marks(&t, axis, &displacement);
        let chattering = self
            .window
            .back()
            .is_some_and(|s| s.axes[axis].flags & FLAG_CHATTER != 0);
        let title = format!(
            " {name}: displacement, µm (probe cyan, estimate yellow{}){} ",
            if marks.is_empty() {
                ""
            } else {
                ", chatter red"
            },
            if chattering { " (CHATTER)" } else { "" }
        );
        frame.render_widget(chart(&title, &t, &displacement, &marks), disp);
        let limit = self.series(&t, |s| s.axes[axis].force_limit_n);
        let applied = self.series(&t, |s| s.axes[axis].force_applied_n);
        let (forces, limit_note) = force_traces(applied, limit);
        let saturated = self
            .window
            .back()
            .is_some_and(|s| s.axes[axis].flags & FLAG_FORCE_SATURATED != 0);
        let title = format!(
            " {name}: control force, N (applied green, {limit_note}){} ",
            if saturated { " (SATURATED)" } else { "" }
        );
        frame.render_widget(chart(&title, &t, &forces, &[]), force);
        let fc = self.series(&t, |s| s.axes[axis].estimated_cutting_force_n);
        let cut = [("estimated", Color::Magenta, fc)];
        frame.render_widget(
            chart(&format!(" {name}: cutting force, N "), &t, &cut, &[]),
            cutting,
        );
    }

    /// Indices into the window to plot, and their times relative to the latest sample, ms.
    fn times_ms(&self) -> Vec<(usize, f64)> {
        let Some(latest) = self.window.back() else {
            return Vec::new();
        };
        let stride = self.window.len().div_ceil(MAX_POINTS).max(1);
        (0..self.window.len())
            .rev()
            .step_by(stride)
            .map(|i| {
                let dt_ns = latest.timestamp_ns as f64 - self.window[i].timestamp_ns as f64;
                (i, -dt_ns / 1e6)
            })
            .collect()
    }

    /// The plotted samples of `axis` with [`FLAG_CHATTER`] set, at the top of `traces`' range:
    /// the chatter episode as a red band over the plot.
    fn chatter_marks(
        &self,
        t: &[(usize, f64)],
        axis: usize,
        traces: &[Trace<'_>],
    ) -> Vec<(f64, f64)> {
        let top = y_bounds(traces).1;
        t.iter()
            .filter(|&&(i, _)| self.window[i].axes[axis].flags & FLAG_CHATTER != 0)
            .map(|&(_, x)| (x, top))
            .collect()
    }

    fn series(&self, t: &[(usize, f64)], f: impl Fn(&TelemetrySample) -> f64) -> Vec<(f64, f64)> {
        t.iter()
            .map(|&(i, x)| (x, f(&self.window[i])))
            .filter(|(_, y)| y.is_finite())
            .collect()
    }
}

fn loss_line(g: &GapTracker) -> Line<'static> {
    let style = if g.missing > 0 {
        Style::default().fg(Color::Red)
    } else {
        Style::default()
    };
    let last = g.ranges.last().map_or(String::new(), |r| {
        format!(", last {}..={}", r.first, r.last)
    });
    Line::from(vec![Span::styled(
        format!(
            "received {}  gaps {} ({} samples missing{last})  ring drops {}  restarts {}",
            g.received,
            g.gaps,
            g.missing,
            g.ring_drops(),
            g.restarts
        ),
        style,
    )])
}

/// The force chart's traces and how its title names the limit. The chart is scaled to the
/// applied force: the limits (red) are drawn only when inside that range, else the title
/// gives their value, so a force of a few newtons against +/-365 N is not a flat line.
fn force_traces(applied: Vec<(f64, f64)>, limit: Vec<(f64, f64)>) -> (Vec<Trace<'static>>, String) {
    let (lo, hi) = y_bounds(&[("applied", Color::Green, applied.clone())]);
    let level = limit.iter().map(|&(_, y)| y.abs()).fold(0.0, f64::max);
    let (show_plus, show_minus) = (level > 0.0 && level <= hi, level > 0.0 && -level >= lo);
    let mut traces: Vec<Trace<'static>> = vec![("applied", Color::Green, applied)];
    if show_minus {
        let neg: Vec<(f64, f64)> = limit.iter().map(|&(x, y)| (x, -y)).collect();
        traces.push(("-limit", Color::Red, neg));
    }
    let note = if limit.is_empty() {
        "no limit yet".to_string()
    } else if show_plus || show_minus {
        "limit red".to_string()
    } else {
        format!("limit ±{level:.0} N off scale")
    };
    if show_plus {
        traces.push(("+limit", Color::Red, limit));
    }
    (traces, note)
}

/// A line chart of some traces over a common time axis (ms, latest at 0), with `marks` (the
/// chatter episode's samples) as red points.
fn chart<'a>(
    title: &str,
    t: &[(usize, f64)],
    traces: &'a [Trace<'a>],
    marks: &'a [(f64, f64)],
) -> Chart<'a> {
    let x_min = t.last().map_or(-1.0, |&(_, x)| x.min(-1e-3));
    let (y_min, y_max) = y_bounds(traces);
    let mut datasets: Vec<Dataset<'a>> = traces
        .iter()
        .map(|(name, color, points)| {
            Dataset::default()
                .name(*name)
                .marker(Marker::Braille)
                .graph_type(GraphType::Line)
                .style(Style::default().fg(*color))
                .data(points)
        })
        .collect();
    if !marks.is_empty() {
        datasets.push(
            Dataset::default()
                .name("chatter")
                .marker(Marker::Block)
                .graph_type(GraphType::Scatter)
                .style(Style::default().fg(Color::Red))
                .data(marks),
        );
    }
    Chart::new(datasets)
        .block(Block::bordered().title(title.to_string()))
        .x_axis(
            Axis::default()
                .bounds([x_min, 0.0])
                .labels([format!("{x_min:.1} ms"), "0".to_string()]),
        )
        .y_axis(
            Axis::default()
                .bounds([y_min, y_max])
                .labels([format!("{y_min:.3}"), format!("{y_max:.3}")]),
        )
}

/// Y range covering all traces, with 5 % headroom; [-1, 1] when empty or flat.
fn y_bounds(traces: &[Trace<'_>]) -> (f64, f64) {
    let ys = traces
        .iter()
        .flat_map(|(_, _, p)| p.iter().map(|&(_, y)| y));
    let (lo, hi) = ys.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), y| {
        (lo.min(y), hi.max(y))
    });
    if !(lo.is_finite() && hi.is_finite()) {
        return (-1.0, 1.0);
    }
    let pad = ((hi - lo) * 0.05).max(1e-9);
    (lo - pad, hi + pad)
}

/// The chatter banner of a sample: every axis with [`FLAG_CHATTER`] set, its frequency, its
/// severity and how long the episode has lasted; `None` while no axis chatters.
pub fn chatter_banner(s: &TelemetrySample) -> Option<String> {
    let axes: Vec<String> = s
        .axes
        .iter()
        .zip(AXIS_NAMES)
        .filter(|(a, _)| a.flags & FLAG_CHATTER != 0)
        .map(|(a, name)| {
            let since = if a.chatter_since_ns != 0 && a.chatter_since_ns <= s.timestamp_ns {
                format!(
                    " for {:.1} s",
                    (s.timestamp_ns - a.chatter_since_ns) as f64 * 1e-9
                )
            } else {
                String::new()
            };
            format!(
                "{name} {:.0} Hz, severity {:.1}{since}",
                a.chatter_frequency_hz, a.chatter_severity
            )
        })
        .collect();
    (!axes.is_empty()).then(|| format!("CHATTER: {}", axes.join("; ")))
}

/// The header's fault field: the code, and while one is latched its reason.
fn fault_text(code: u32) -> String {
    if code == 0 {
        "fault 0".to_string()
    } else {
        format!("fault {code}: {}", lathe_control::fault_code_reason(code))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ratatui::Terminal;
    use ratatui::backend::TestBackend;

    /// A frame of `scope` as text, one line per row.
    fn rendered(scope: &Scope) -> Vec<String> {
        let mut terminal =
            Terminal::new(TestBackend::new(240, 40)).unwrap_or_else(|e| panic!("{e}"));
        terminal
            .draw(|f| scope.draw(f, &GapTracker::default()))
            .unwrap_or_else(|e| panic!("{e}"));
        let buffer = terminal.backend().buffer();
        let width = buffer.area.width as usize;
        buffer
            .content
            .chunks(width)
            .map(|row| row.iter().map(|c| c.symbol()).collect())
            .collect()
    }

    fn chattering(k: u64, tangential: bool) -> TelemetrySample {
        let mut s = TelemetrySample {
            cycle: k,
            timestamp_ns: 1_000_000_000 + k * 100_000,
            ..Default::default()
        };
        for (i, a) in s.axes.iter_mut().enumerate() {
            a.measured_m = 1e-7 * (k as f64 * 0.3).sin();
            a.chatter_frequency_hz = 846.4;
            a.chatter_severity = 4.04;
            if i == 1 && tangential {
                a.flags |= FLAG_CHATTER;
                a.chatter_since_ns = 1_000_000_000;
            }
        }
        s
    }

    /// While FLAG_CHATTER is set, the header carries the banner (axis, frequency, severity,
    /// duration), the axis' displacement plot says so and marks the episode; without it,
    /// neither.
    #[test]
    fn a_chatter_episode_shows_a_banner_and_is_marked_on_the_plot() {
        let mut scope = Scope::new(1000, LinkStatus::default());
        for k in 0..500 {
            scope.push(&chattering(k, false));
        }
        let quiet = rendered(&scope);
        assert!(!quiet.iter().any(|l| l.contains("CHATTER")), "{quiet:#?}");
        for k in 500..1000 {
            scope.push(&chattering(k, true));
        }
        let frame = rendered(&scope);
        let banner = frame
            .iter()
            .find(|l| l.contains("CHATTER:"))
            .unwrap_or_else(|| panic!("no banner: {frame:#?}"));
        assert!(
            banner.contains("CHATTER: tangential 846 Hz, severity 4.0 for 0.1 s"),
            "{banner}"
        );
        assert!(!banner.contains("radial"), "{banner}");
        assert!(
            frame
                .iter()
                .any(|l| l.contains("tangential: displacement") && l.contains("(CHATTER)")),
            "{frame:#?}"
        );
        assert!(
            frame.iter().any(|l| l.contains("chatter red")),
            "the episode is marked: {frame:#?}"
        );
        assert_eq!(
            chatter_banner(&chattering(0, false)),
            None,
            "no banner without the flag"
        );
    }

    fn points(ys: &[f64]) -> Vec<(f64, f64)> {
        ys.iter()
            .enumerate()
            .map(|(i, &y)| (-(i as f64), y))
            .collect()
    }

    #[test]
    fn the_force_chart_follows_the_force_and_shows_the_limit_only_in_range() {
        // 7-14 N against +/-365 N: no limit traces, the range is the force's.
        let (traces, note) = force_traces(points(&[7.0, 14.0, 9.0]), points(&[365.0; 3]));
        assert_eq!(traces.len(), 1);
        assert_eq!(note, "limit ±365 N off scale");
        let (lo, hi) = y_bounds(&traces);
        assert!(lo > 6.0 && hi < 15.0, "{lo}..{hi}");
        // A force reaching +365 N: the +limit is drawn, the -limit (far below) is not.
        let (traces, note) = force_traces(points(&[100.0, 365.0, 200.0]), points(&[365.0; 3]));
        let names: Vec<&str> = traces.iter().map(|t| t.0).collect();
        assert_eq!(names, ["applied", "+limit"]);
        assert_eq!(note, "limit red");
        // Saturated both ways: both limits.
        let (traces, _) = force_traces(points(&[-365.0, 365.0]), points(&[365.0; 2]));
        assert_eq!(traces.len(), 3);
        // Before any sample.
        assert_eq!(force_traces(Vec::new(), Vec::new()).1, "no limit yet");
    }
}
