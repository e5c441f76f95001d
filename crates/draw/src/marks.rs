//! A picture as a list of marks in pixel coordinates (y down), written out as SVG
//! ([`to_svg`]) or painted into an RGB frame ([`paint`]): one geometry behind the
//! figures of `farm plot` and the frames of Gymnasium's `rgb_array` render mode.
//!
//! Frames carry no text: painting text needs a font and a shaper (resvg's), and a frame
//! is for watching the vehicle, not reading labels. So the Python package links
//! tiny-skia alone and figures keep their text through SVG.

use super::svg::escape;
use std::fmt::Write;

/// A colour (`#rrggbb` or `white`) with its opacity.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Paint {
    pub colour: &'static str,
    pub opacity: f64,
}

/// An opaque paint of `colour`.
pub const fn solid(colour: &'static str) -> Paint {
    Paint {
        colour,
        opacity: 1.0,
    }
}

/// How a shape is filled and outlined.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Style {
    pub fill: Option<Paint>,
    pub stroke: Option<Paint>,
    pub stroke_width: f64,
    /// Dash and gap lengths of the outline.
    pub dash: Option<[f64; 2]>,
    pub round_join: bool,
    /// Paint only inside this rectangle [x, y, width, height].
    pub clip: Option<[f64; 4]>,
}

impl Style {
    /// Filled with `fill`, no outline.
    pub const fn filled(fill: Paint) -> Style {
        Style {
            fill: Some(fill),
            stroke: None,
            stroke_width: 1.0,
            dash: None,
            round_join: false,
            clip: None,
        }
    }

    /// Outlined with `stroke` at `width`, no fill.
    pub const fn stroked(stroke: Paint, width: f64) -> Style {
        Style {
            fill: None,
            stroke: Some(stroke),
            stroke_width: width,
            dash: None,
            round_join: false,
            clip: None,
        }
    }

    /// This style with an outline of `stroke` at `width` too.
    pub const fn with_stroke(mut self, stroke: Paint, width: f64) -> Style {
        self.stroke = Some(stroke);
        self.stroke_width = width;
        self
    }

    /// This style with a dashed outline.
    pub const fn dashed(mut self, dash: f64, gap: f64) -> Style {
        self.dash = Some([dash, gap]);
        self
    }
}

/// Where a text's anchor point sits on it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Anchor {
    Start,
    Middle,
    End,
}

/// One element of a picture.
#[derive(Debug, Clone, PartialEq)]
pub enum Mark {
    Rect {
        /// [x, y, width, height].
        rect: [f64; 4],
        style: Style,
    },
    Circle {
        centre: [f64; 2],
        radius: f64,
        style: Style,
    },
    Line {
        from: [f64; 2],
        to: [f64; 2],
        style: Style,
    },
    /// An open path through the points.
    Polyline { points: Vec<[f64; 2]>, style: Style },
    /// A closed shape.
    Polygon { points: Vec<[f64; 2]>, style: Style },
    /// Text with its baseline at `at`; SVG only.
    Text {
        at: [f64; 2],
        size: f64,
        anchor: Anchor,
        fill: &'static str,
        text: String,
    },
}

/// The marks as SVG elements, one per line. A clip rectangle becomes a `clipPath` named
/// `clip-{n}` (numbered in order within these marks) written before its first use.
pub fn to_svg(marks: &[Mark]) -> String {
    let mut svg = String::new();
    let mut clips: Vec<[f64; 4]> = Vec::new();
    for mark in marks {
        let clip_id = mark_style(mark).and_then(|s| s.clip).map(|rect| {
            clips.iter().position(|&c| c == rect).unwrap_or_else(|| {
                let [x, y, w, h] = rect;
                let _ = writeln!(
                    svg,
                    r#"<clipPath id="clip-{}"><rect x="{x:.1}" y="{y:.1}" width="{w:.1}" height="{h:.1}"/></clipPath>"#,
                    clips.len()
                );
                clips.push(rect);
                clips.len() - 1
            })
        });
        let attributes = |style: &Style| style_attributes(style, clip_id);
        let _ = match mark {
            Mark::Rect {
                rect: [x, y, w, h],
                style,
            } => writeln!(
                svg,
                r#"<rect x="{x:.1}" y="{y:.1}" width="{w:.1}" height="{h:.1}"{}/>"#,
                attributes(style)
            ),
            Mark::Circle {
                centre: [cx, cy],
                radius,
                style,
            } => writeln!(
                svg,
                r#"<circle cx="{cx:.1}" cy="{cy:.1}" r="{radius:.1}"{}/>"#,
                attributes(style)
            ),
            Mark::Line {
                from: [x1, y1],
                to: [x2, y2],
                style,
            } => writeln!(
                svg,
                r#"<line x1="{x1:.1}" y1="{y1:.1}" x2="{x2:.1}" y2="{y2:.1}"{}/>"#,
                attributes(style)
            ),
            Mark::Polyline { points, style } => writeln!(
                svg,
                r#"<polyline points="{}"{}/>"#,
                point_list(points),
                attributes(style)
            ),
            Mark::Polygon { points, style } => writeln!(
                svg,
                r#"<polygon points="{}"{}/>"#,
                point_list(points),
                attributes(style)
            ),
            Mark::Text {
                at: [x, y],
                size,
                anchor,
                fill,
                text,
            } => {
                let anchor = match anchor {
                    Anchor::Start => "",
                    Anchor::Middle => r#" text-anchor="middle""#,
                    Anchor::End => r#" text-anchor="end""#,
                };
                writeln!(
                    svg,
                    r#"<text x="{x:.1}" y="{y:.1}" font-size="{size}"{anchor} fill="{fill}">{}</text>"#,
                    escape(text)
                )
            }
        };
    }
    svg
}

fn mark_style(mark: &Mark) -> Option<&Style> {
    match mark {
        Mark::Rect { style, .. }
        | Mark::Circle { style, .. }
        | Mark::Line { style, .. }
        | Mark::Polyline { style, .. }
        | Mark::Polygon { style, .. } => Some(style),
        Mark::Text { .. } => None,
    }
}

fn point_list(points: &[[f64; 2]]) -> String {
    let mut list = String::new();
    for (i, [x, y]) in points.iter().enumerate() {
        let _ = write!(list, "{}{x:.1},{y:.1}", if i == 0 { "" } else { " " });
    }
    list
}

fn style_attributes(style: &Style, clip_id: Option<usize>) -> String {
    let mut out = String::new();
    match style.fill {
        None => out.push_str(r#" fill="none""#),
        Some(fill) => {
            let _ = write!(out, r#" fill="{}""#, fill.colour);
            if fill.opacity < 1.0 {
                let _ = write!(out, r#" fill-opacity="{}""#, fill.opacity);
            }
        }
    }
    if let Some(stroke) = style.stroke {
        let _ = write!(out, r#" stroke="{}""#, stroke.colour);
        if stroke.opacity < 1.0 {
            let _ = write!(out, r#" stroke-opacity="{}""#, stroke.opacity);
        }
        if style.stroke_width != 1.0 {
            let _ = write!(out, r#" stroke-width="{}""#, style.stroke_width);
        }
        if let Some([dash, gap]) = style.dash {
            let _ = write!(out, r#" stroke-dasharray="{dash} {gap}""#);
        }
        if style.round_join {
            out.push_str(r#" stroke-linejoin="round""#);
        }
    }
    if let Some(id) = clip_id {
        let _ = write!(out, r#" clip-path="url(#clip-{id})""#);
    }
    out
}

/// The most pixels a frame is painted into: 64 M (256 MiB of RGBA).
pub const MAX_PIXELS: u64 = 64_000_000;

/// An RGB image, row by row from the top, three bytes a pixel.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Frame {
    pub width: usize,
    pub height: usize,
    pub rgb: Vec<u8>,
}

/// Paints `marks` (text skipped) on white into a frame of the region [x, y, width,
/// height] of their coordinates, at `scale` pixels per unit.
pub fn paint(marks: &[Mark], region: [f64; 4], scale: f32) -> Result<Frame, String> {
    use tiny_skia::{FillRule, Mask, PathBuilder, Pixmap, Rect, Transform};
    let [left, top, width, height] = region;
    let (w, h) = (
        (width * scale as f64).round(),
        (height * scale as f64).round(),
    );
    if !(w >= 1.0 && h >= 1.0) {
        return Err(format!(
            "a frame of {width} x {height} at scale {scale} is empty"
        ));
    }
    // A 10 km site drawn at its natural scale asked for a pixmap of many GiB, and the
    // allocation aborted the process (the Python interpreter with it).
    if w * h > MAX_PIXELS as f64 {
        return Err(format!(
            "a {w} x {h} pixel image (at scale {scale}) is too large to render, at most {} M pixels: lower the scale",
            MAX_PIXELS / 1_000_000
        ));
    }
    let (w, h) = (w as u32, h as u32);
    let mut pixmap = Pixmap::new(w, h).ok_or("frame too large to render")?;
    pixmap.fill(tiny_skia::Color::WHITE);
    let transform = Transform::from_translate(-left as f32, -top as f32).post_scale(scale, scale);
    let mut masks: Vec<([f64; 4], Mask)> = Vec::new();
    for mark in marks {
        let Some(style) = mark_style(mark) else {
            continue;
        };
        let pt = |p: &[f64; 2]| (p[0] as f32, p[1] as f32);
        let path = match mark {
            Mark::Rect {
                rect: [x, y, rw, rh],
                ..
            } => Rect::from_xywh(*x as f32, *y as f32, *rw as f32, *rh as f32)
                .map(PathBuilder::from_rect),
            Mark::Circle { centre, radius, .. } => {
                let (cx, cy) = pt(centre);
                PathBuilder::from_circle(cx, cy, *radius as f32)
            }
            Mark::Line { from, to, .. } => {
                let mut builder = PathBuilder::new();
                let ((x1, y1), (x2, y2)) = (pt(from), pt(to));
                builder.move_to(x1, y1);
                builder.line_to(x2, y2);
                builder.finish()
            }
            Mark::Polyline { points, .. } | Mark::Polygon { points, .. } => {
                let mut builder = PathBuilder::new();
                for (i, p) in points.iter().enumerate() {
                    let (x, y) = pt(p);
                    if i == 0 {
                        builder.move_to(x, y);
                    } else {
                        builder.line_to(x, y);
                    }
                }
                if matches!(mark, Mark::Polygon { .. }) {
                    builder.close();
                }
                builder.finish()
            }
            Mark::Text { .. } => None,
        };
        // Degenerate shapes (a zero-length line, a zero radius) paint nothing, as in SVG.
        let Some(path) = path else { continue };
        let mask = match style.clip {
            None => None,
            Some(rect) => {
                let index = match masks.iter().position(|(r, _)| *r == rect) {
                    Some(index) => index,
                    None => {
                        let mut mask = Mask::new(w, h).ok_or("frame too large to render")?;
                        let [x, y, cw, ch] = rect;
                        if let Some(r) = Rect::from_xywh(x as f32, y as f32, cw as f32, ch as f32) {
                            mask.fill_path(
                                &PathBuilder::from_rect(r),
                                FillRule::Winding,
                                true,
                                transform,
                            );
                        }
                        masks.push((rect, mask));
                        masks.len() - 1
                    }
                };
                Some(&masks[index].1)
            }
        };
        if let Some(fill) = style.fill {
            pixmap.fill_path(&path, &shader(fill)?, FillRule::Winding, transform, mask);
        }
        if let Some(stroke_paint) = style.stroke {
            let stroke = tiny_skia::Stroke {
                width: style.stroke_width as f32,
                line_join: if style.round_join {
                    tiny_skia::LineJoin::Round
                } else {
                    tiny_skia::LineJoin::Miter
                },
                dash: style
                    .dash
                    .and_then(|[d, g]| tiny_skia::StrokeDash::new(vec![d as f32, g as f32], 0.0)),
                ..tiny_skia::Stroke::default()
            };
            pixmap.stroke_path(&path, &shader(stroke_paint)?, &stroke, transform, mask);
        }
    }
    // The background is opaque white, so every pixel is opaque and dropping alpha from
    // the premultiplied pixels is exact.
    let rgb = pixmap
        .data()
        .chunks_exact(4)
        .flat_map(|p| [p[0], p[1], p[2]])
        .collect();
    Ok(Frame {
        width: w as usize,
        height: h as usize,
        rgb,
    })
}

fn shader(paint: Paint) -> Result<tiny_skia::Paint<'static>, String> {
    let [r, g, b] = rgb(paint.colour)?;
    let mut shader = tiny_skia::Paint::default();
    shader.set_color_rgba8(
        r,
        g,
        b,
        (paint.opacity.clamp(0.0, 1.0) * 255.0).round() as u8,
    );
    shader.anti_alias = true;
    Ok(shader)
}

/// `#rrggbb` or `white` as bytes.
fn rgb(colour: &str) -> Result<[u8; 3], String> {
    if colour == "white" {
        return Ok([255; 3]);
    }
    let hex = colour
        .strip_prefix('#')
        .filter(|h| h.len() == 6 && h.is_ascii())
        .ok_or_else(|| format!("colour {colour:?} is not #rrggbb"))?;
    let byte = |i: usize| u8::from_str_radix(&hex[i..i + 2], 16);
    match (byte(0), byte(2), byte(4)) {
        (Ok(r), Ok(g), Ok(b)) => Ok([r, g, b]),
        _ => Err(format!("colour {colour:?} is not #rrggbb")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const INK: Paint = solid("#1d3557");

    #[test]
    fn svg_writes_each_mark_with_its_style() {
        let clip = [0.0, 0.0, 10.0, 10.0];
        let marks = vec![
            Mark::Rect {
                rect: [0.0, 0.0, 10.0, 10.0],
                style: Style::filled(solid("white")),
            },
            Mark::Circle {
                centre: [5.0, 5.0],
                radius: 3.0,
                style: Style {
                    clip: Some(clip),
                    ..Style::stroked(INK, 2.0).dashed(4.0, 3.0)
                },
            },
            Mark::Text {
                at: [1.0, 2.0],
                size: 12.0,
                anchor: Anchor::End,
                fill: "#333",
                text: "a < b".into(),
            },
        ];
        let svg = to_svg(&marks);
        assert_eq!(
            svg,
            concat!(
                "<rect x=\"0.0\" y=\"0.0\" width=\"10.0\" height=\"10.0\" fill=\"white\"/>\n",
                "<clipPath id=\"clip-0\"><rect x=\"0.0\" y=\"0.0\" width=\"10.0\" height=\"10.0\"/></clipPath>\n",
                "<circle cx=\"5.0\" cy=\"5.0\" r=\"3.0\" fill=\"none\" stroke=\"#1d3557\" stroke-width=\"2\" stroke-dasharray=\"4 3\" clip-path=\"url(#clip-0)\"/>\n",
                "<text x=\"1.0\" y=\"2.0\" font-size=\"12\" text-anchor=\"end\" fill=\"#333\">a &lt; b</text>\n",
            )
        );
    }

    #[test]
    fn a_frame_paints_shapes_where_they_are_and_respects_the_clip() {
        let marks = vec![
            Mark::Rect {
                rect: [10.0, 10.0, 20.0, 20.0],
                style: Style::filled(INK),
            },
            // Clipped to the left half of the frame: its right half must stay white.
            Mark::Circle {
                centre: [60.0, 20.0],
                radius: 8.0,
                style: Style {
                    clip: Some([0.0, 0.0, 60.0, 40.0]),
                    ..Style::filled(solid("#e63946"))
                },
            },
        ];
        let frame = paint(&marks, [0.0, 0.0, 80.0, 40.0], 1.0).unwrap();
        assert_eq!((frame.width, frame.height), (80, 40));
        let at = |x: usize, y: usize| {
            let i = 3 * (y * frame.width + x);
            [frame.rgb[i], frame.rgb[i + 1], frame.rgb[i + 2]]
        };
        assert_eq!(at(20, 20), [0x1d, 0x35, 0x57]);
        assert_eq!(at(2, 2), [255, 255, 255]);
        assert_eq!(at(56, 20), [0xe6, 0x39, 0x46]);
        assert_eq!(at(64, 20), [255, 255, 255]);
        // Twice the scale, a region shifted by 10: the square's corner moves to (0, 0).
        let frame = paint(&marks, [10.0, 10.0, 20.0, 20.0], 2.0).unwrap();
        assert_eq!((frame.width, frame.height), (40, 40));
        assert!(frame.rgb.chunks(3).all(|p| p == [0x1d, 0x35, 0x57]));
    }

    #[test]
    fn oversized_frames_and_bad_colours_are_refused() {
        let err = paint(&[], [0.0, 0.0, 1e5, 1e5], 1.0).unwrap_err();
        assert!(err.contains("too large to render"), "{err}");
        let marks = [Mark::Rect {
            rect: [0.0, 0.0, 1.0, 1.0],
            style: Style::filled(solid("teal")),
        }];
        let err = paint(&marks, [0.0, 0.0, 2.0, 2.0], 1.0).unwrap_err();
        assert!(err.contains("not #rrggbb"), "{err}");
    }
}
