//! PNG line plots of curves over the number of components, and the colour range the pictures take.

use super::Result;
use morphface::model::evaluate::CurvePoint;
use plotters::prelude::*;
use std::path::Path;

/// DejaVu Sans Mono (Bitstream Vera licence, data/fonts/LICENSE), registered once.
fn register_font() -> Result<()> {
    static FONT: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    let ok = *FONT.get_or_init(|| {
        plotters::style::register_font(
            "sans-serif",
            FontStyle::Normal,
            include_bytes!("../../../data/fonts/DejaVuSansMono.ttf"),
        )
        .is_ok()
    });
    if ok {
        Ok(())
    } else {
        Err("the plot font could not be loaded".into())
    }
}

/// One curve: its name and points (with a ±sd band when `sd > 0`).
pub struct Series<'a> {
    pub name: &'a str,
    pub points: &'a [CurvePoint],
}

const COLOURS: [RGBColor; 4] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
];

/// Draws `series` into a 720 × 480 PNG at `path`.
pub fn curves(path: &Path, title: &str, x_label: &str, y_label: &str, series: &[Series]) -> Result<()> {
    register_font()?;
    let e = |e: &dyn std::fmt::Display| format!("{}: {e}", path.display());
    let all = series.iter().flat_map(|s| s.points.iter());
    let x_max = all.clone().map(|p| p.components as f64).fold(1.0, f64::max);
    let y_max = all.map(|p| p.mean + p.sd).fold(0.0, f64::max).max(1e-12) * 1.05;
    let root = BitMapBackend::new(path, (720, 480)).into_drawing_area();
    root.fill(&WHITE).map_err(|x| e(&x))?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(44)
        .y_label_area_size(64)
        .build_cartesian_2d(0f64..x_max, 0f64..y_max)
        .map_err(|x| e(&x))?;
    chart
        .configure_mesh()
        .x_desc(x_label)
        .y_desc(y_label)
        .label_style(("sans-serif", 13))
        // Components are counts: whole-number ticks, and a quiet grid.
        .x_label_formatter(&|x| format!("{x:.0}"))
        .light_line_style(WHITE)
        .draw()
        .map_err(|x| e(&x))?;
    for (i, s) in series.iter().enumerate() {
        let colour = COLOURS[i % COLOURS.len()];
        if s.points.iter().any(|p| p.sd > 0.0) {
            let upper = s.points.iter().map(|p| (p.components as f64, p.mean + p.sd));
            let lower = s
                .points
                .iter()
                .rev()
                .map(|p| (p.components as f64, (p.mean - p.sd).max(0.0)));
            chart
                .draw_series(std::iter::once(Polygon::new(
                    upper.chain(lower).collect::<Vec<_>>(),
                    colour.mix(0.15),
                )))
                .map_err(|x| e(&x))?;
        }
        chart
            .draw_series(LineSeries::new(
                s.points.iter().map(|p| (p.components as f64, p.mean)),
                colour.stroke_width(2),
            ))
            .map_err(|x| e(&x))?
            .label(s.name)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2)));
        chart
            .draw_series(
                s.points
                    .iter()
                    .map(|p| Circle::new((p.components as f64, p.mean), 3, colour.filled())),
            )
            .map_err(|x| e(&x))?;
    }
    chart
        .configure_series_labels()
        // Out of the curves' way: they end high (compactness) or low (errors).
        .position(
            if series
                .iter()
                .filter_map(|s| s.points.last())
                .any(|p| p.mean > 0.5 * y_max)
            {
                SeriesLabelPosition::LowerRight
            } else {
                SeriesLabelPosition::UpperRight
            },
        )
        .label_font(("sans-serif", 14))
        .border_style(BLACK)
        .background_style(WHITE.mix(0.9))
        .draw()
        .map_err(|x| e(&x))?;
    root.present().map_err(|x| e(&x))?;
    Ok(())
}

/// One panel of a rendering: a mesh, a title, optional per-vertex values.
pub struct Panel {
    pub mesh: morphface::mesh::TriMesh,
    pub title: String,
    pub values: Option<Vec<f64>>,
}

/// Renders `panels` side by side (all framed as the first one, so they share
/// a scale), with titles and, when a panel is coloured, a colour bar for
/// `range` labelled `label`; writes a PNG.
pub fn render_panels(
    path: &Path,
    panels: &[Panel],
    range: [f64; 2],
    label: &str,
    yaw_deg: f64,
    pitch_deg: f64,
    size: usize,
) -> Result<()> {
    use morphface::render::{Image, RenderOptions, ScalarColouring, colour_map, render};
    register_font()?;
    let (pw, ph, title_h) = (size, size * 7 / 6, 40);
    let bar_w = if panels.iter().any(|p| p.values.is_some()) {
        110
    } else {
        0
    };
    let (w, h) = (pw * panels.len() + bar_w, ph + title_h);
    let mut canvas = Image::new(w, h, [255, 255, 255]);
    let frame = panels.first().map(|p| p.mesh.positions.clone()).unwrap_or_default();
    for (i, p) in panels.iter().enumerate() {
        let img = render(
            &p.mesh,
            &RenderOptions {
                width: pw,
                height: ph,
                yaw_deg,
                pitch_deg,
                colouring: p.values.as_ref().map(|v| ScalarColouring { values: v, range }),
                frame: Some(&frame),
                ..Default::default()
            },
        );
        canvas.blit(&img, i * pw, title_h);
    }
    if bar_w > 0 {
        let (x0, y0, bh) = (pw * panels.len() + 20, title_h + 30, ph - 80);
        for y in 0..bh {
            let c = colour_map(1.0 - y as f64 / (bh - 1).max(1) as f64);
            for x in x0..x0 + 22 {
                let s = 3 * ((y0 + y) * w + x);
                canvas.rgb[s..s + 3].copy_from_slice(&c);
            }
        }
    }
    {
        let e = |e: &dyn std::fmt::Display| format!("{}: {e}", path.display());
        let root = BitMapBackend::with_buffer(&mut canvas.rgb, (w as u32, h as u32)).into_drawing_area();
        for (i, p) in panels.iter().enumerate() {
            root.draw(&Text::new(
                p.title.clone(),
                ((i * pw + 12) as i32, 10),
                ("sans-serif", 20),
            ))
            .map_err(|x| e(&x))?;
        }
        if bar_w > 0 {
            let (x0, y0, bh) = ((pw * panels.len() + 20) as i32, (title_h + 30) as i32, (ph - 80) as i32);
            let fmt = |v: f64| {
                if v.abs() >= 100.0 {
                    format!("{v:.0}")
                } else {
                    format!("{v:.2}")
                }
            };
            root.draw(&Text::new(fmt(range[1]), (x0 + 26, y0 - 6), ("sans-serif", 14)))
                .map_err(|x| e(&x))?;
            root.draw(&Text::new(fmt(range[0]), (x0 + 26, y0 + bh - 8), ("sans-serif", 14)))
                .map_err(|x| e(&x))?;
            root.draw(&Text::new(label.to_string(), (x0 - 12, y0 - 26), ("sans-serif", 13)))
                .map_err(|x| e(&x))?;
            root.present().map_err(|x| e(&x))?;
        } else {
            root.present().map_err(|x| e(&x))?;
        }
    }
    let tmp = path.with_extension("png.partial");
    image::save_buffer_with_format(
        &tmp,
        &canvas.rgb,
        w as u32,
        h as u32,
        image::ColorType::Rgb8,
        image::ImageFormat::Png,
    )
    .map_err(|e| format!("{}: {e}", path.display()))?;
    std::fs::rename(&tmp, path).map_err(|e| format!("{}: {e}", path.display()))?;
    Ok(())
}

/// A colour scale's `--range LOW,HIGH`.
pub(crate) fn parse_range(r: &str) -> Result<[f64; 2]> {
    let v: Vec<f64> = r.split(',').filter_map(|x| x.trim().parse().ok()).collect();
    match v[..] {
        [lo, hi] if lo.is_finite() && hi.is_finite() && hi > lo => Ok([lo, hi]),
        _ => Err(format!("--range takes LOW,HIGH with LOW < HIGH, got '{r}'")),
    }
}
