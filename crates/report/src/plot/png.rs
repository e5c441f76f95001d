//! SVG to PNG with resvg, using a bundled copy of DejaVu Sans so that text renders the
//! same on every machine, including one with no fonts installed.

use resvg::{tiny_skia, usvg};
use std::sync::{Arc, OnceLock};

/// DejaVu Sans Book (Bitstream Vera licence, see `fonts/DejaVuSans-LICENSE.txt`).
static DEJAVU_SANS: &[u8] = include_bytes!("fonts/DejaVuSans.ttf");

/// PNG pixels per SVG pixel: figures are drawn at 2× for print and high-DPI screens.
pub const PNG_SCALE: f32 = 2.0;

fn fonts() -> Arc<usvg::fontdb::Database> {
    static FONTS: OnceLock<Arc<usvg::fontdb::Database>> = OnceLock::new();
    FONTS
        .get_or_init(|| {
            let mut db = usvg::fontdb::Database::new();
            db.load_font_data(DEJAVU_SANS.to_vec());
            // Whatever family a figure names, the bundled font is what there is.
            db.set_sans_serif_family(super::svg::FONT_FAMILY);
            Arc::new(db)
        })
        .clone()
}

/// Rasterises `svg` at [`PNG_SCALE`]; an error names what resvg rejected.
pub fn render(svg: &str) -> Result<Vec<u8>, String> {
    rasterise(svg, PNG_SCALE)?
        .encode_png()
        .map_err(|e| format!("PNG encoding failed: {e}"))
}

/// The most pixels a figure is rasterised to: 64 M (256 MiB of RGBA).
pub const MAX_PIXELS: u64 = 64_000_000;

/// Rasterises `svg` at `scale` pixels per SVG pixel into premultiplied RGBA (what the
/// Python package hands Gymnasium's `rgb_array` render mode).
pub fn rasterise(svg: &str, scale: f32) -> Result<tiny_skia::Pixmap, String> {
    let tree = parse(svg)?;
    let size = tree
        .size()
        .to_int_size()
        .scale_by(scale)
        .ok_or("empty SVG")?;
    // A 10 km site drawn at its natural scale asked for a pixmap of many GiB, and the
    // allocation aborted the process (the Python interpreter with it).
    let pixels = size.width() as u64 * size.height() as u64;
    if pixels > MAX_PIXELS {
        return Err(format!(
            "a {} x {} pixel image (at scale {scale}) is too large to render, at most {} M pixels: lower the scale",
            size.width(),
            size.height(),
            MAX_PIXELS / 1_000_000
        ));
    }
    let mut pixmap =
        tiny_skia::Pixmap::new(size.width(), size.height()).ok_or("SVG too large to render")?;
    resvg::render(
        &tree,
        tiny_skia::Transform::from_scale(scale, scale),
        &mut pixmap.as_mut(),
    );
    Ok(pixmap)
}

/// One text element of a figure as the bundled font sets it: its ink in canvas pixels.
#[derive(Debug, Clone, PartialEq)]
pub struct TextBox {
    /// The characters.
    pub text: String,
    /// The smallest font size of its spans as drawn (its transforms' scale applied), in
    /// canvas pixels.
    pub font_size: f32,
    /// Left, top, right, bottom of its glyphs' outlines.
    pub ink: [f32; 4],
}

fn parse(svg: &str) -> Result<usvg::Tree, String> {
    let options = usvg::Options {
        font_family: super::svg::FONT_FAMILY.into(),
        fontdb: fonts(),
        ..usvg::Options::default()
    };
    usvg::Tree::from_str(svg, &options).map_err(|e| format!("invalid SVG: {e}"))
}

/// Every text element of `svg`, laid out with the bundled font (what the PNG shows).
pub fn text_boxes(svg: &str) -> Result<Vec<TextBox>, String> {
    fn walk(group: &usvg::Group, out: &mut Vec<TextBox>) {
        for node in group.children() {
            match node {
                usvg::Node::Group(g) => walk(g, out),
                usvg::Node::Text(t) => {
                    let ink = t.flattened().abs_bounding_box();
                    // A text inside a scaled group is drawn that much smaller.
                    let m = t.abs_transform();
                    let scale = (m.sx * m.sy - m.kx * m.ky).abs().sqrt();
                    out.push(TextBox {
                        text: t.chunks().iter().map(|c| c.text()).collect(),
                        font_size: t
                            .chunks()
                            .iter()
                            .flat_map(|c| c.spans())
                            .map(|s| s.font_size().get() * scale)
                            .fold(f32::INFINITY, f32::min),
                        ink: [ink.left(), ink.top(), ink.right(), ink.bottom()],
                    });
                }
                _ => {}
            }
        }
    }
    let tree = parse(svg)?;
    let mut boxes = Vec::new();
    walk(tree.root(), &mut boxes);
    Ok(boxes)
}

/// Smallest text a printed figure may carry, in points.
pub const MIN_PRINT_POINTS: f32 = 8.0;

/// What is wrong with a figure's text when it is printed `print_width` inches wide:
/// text cut by the canvas edge, two texts whose glyphs overlap or nearly touch side by
/// side, or text smaller than
/// [`MIN_PRINT_POINTS`]. Empty for a figure a reader can read.
pub fn text_problems(svg: &str, print_width: f32) -> Result<Vec<String>, String> {
    let tree = parse(svg)?;
    let (width, height) = (tree.size().width(), tree.size().height());
    let points_per_pixel = print_width * 72.0 / width;
    let boxes = text_boxes(svg)?;
    let mut problems = Vec::new();
    for b in &boxes {
        let [left, top, right, bottom] = b.ink;
        if left < 0.0 || top < 0.0 || right > width || bottom > height {
            problems.push(format!(
                "{:?} is cut by the edge: its glyphs span x {left:.0}–{right:.0}, y {top:.0}–{bottom:.0} on a {width:.0} × {height:.0} canvas",
                b.text
            ));
        }
        let points = b.font_size * points_per_pixel;
        if points < MIN_PRINT_POINTS - 1e-3 {
            problems.push(format!(
                "{:?} is {points:.1} pt at {print_width} in wide ({} px text on a {width:.0} px canvas), under {MIN_PRINT_POINTS} pt",
                b.text, b.font_size
            ));
        }
    }
    // Glyph boxes that share more than a sliver (a pixel's depth) collide on the page;
    // side by side, two texts closer than a gap read as one ("0.25 M0.50 M").
    const SLIVER: f32 = 1.0;
    const GAP: f32 = 4.0;
    for (i, a) in boxes.iter().enumerate() {
        for b in &boxes[i + 1..] {
            let overlap_x = a.ink[2].min(b.ink[2]) - a.ink[0].max(b.ink[0]);
            let overlap_y = a.ink[3].min(b.ink[3]) - a.ink[1].max(b.ink[1]);
            if overlap_y > SLIVER && overlap_x > -GAP {
                problems.push(format!(
                    "{:?} overlaps {:?} or is closer to it than {GAP} px",
                    a.text, b.text
                ));
            }
        }
    }
    Ok(problems)
}
