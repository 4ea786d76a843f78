//! A tiny deterministic software renderer: RGB images drawn from axis-aligned boxes and discs in
//! world coordinates, pixel by pixel (a pixel takes a shape's colour when its centre lies inside
//! it; later shapes paint over earlier ones). No system graphics library, no floating-point
//! accumulation across pixels, so the same state gives the same bytes.

/// Observation images are this many pixels square.
pub const SIZE: usize = 64;

/// An RGB image, row-major from the top-left, 3 bytes per pixel.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Image {
    pub width: usize,
    pub height: usize,
    pub rgb: Vec<u8>,
}

/// Maps a world rectangle [x0, x1] × [y0, y1] onto the image, +y up.
#[derive(Clone, Copy, Debug)]
pub struct View {
    pub x0: f64,
    pub y0: f64,
    pub x1: f64,
    pub y1: f64,
}

impl Image {
    pub fn new(width: usize, height: usize) -> Image {
        Image {
            width,
            height,
            rgb: vec![0; width * height * 3],
        }
    }

    /// The default 64×64 observation.
    pub fn observation() -> Image {
        Image::new(SIZE, SIZE)
    }

    pub fn fill(&mut self, c: [u8; 3]) {
        for px in self.rgb.chunks_exact_mut(3) {
            px.copy_from_slice(&c);
        }
    }

    pub fn pixel(&self, col: usize, row: usize) -> [u8; 3] {
        let i = (row * self.width + col) * 3;
        match self.rgb.get(i..i + 3) {
            Some(p) => [p[0], p[1], p[2]],
            None => [0; 3],
        }
    }

    /// The world point at the centre of pixel (col, row).
    fn centre(&self, v: &View, col: usize, row: usize) -> (f64, f64) {
        let x = v.x0 + (col as f64 + 0.5) * (v.x1 - v.x0) / self.width as f64;
        let y = v.y1 - (row as f64 + 0.5) * (v.y1 - v.y0) / self.height as f64;
        (x, y)
    }

    /// The pixel (col, row) holding the world point, if inside.
    pub fn to_pixel(&self, v: &View, x: f64, y: f64) -> Option<(usize, usize)> {
        let c = ((x - v.x0) / (v.x1 - v.x0) * self.width as f64).floor();
        let r = ((v.y1 - y) / (v.y1 - v.y0) * self.height as f64).floor();
        if c >= 0.0 && r >= 0.0 && (c as usize) < self.width && (r as usize) < self.height {
            Some((c as usize, r as usize))
        } else {
            None
        }
    }

    /// Set every pixel whose centre is `inside`, among those whose centre can lie in the
    /// world box `bbox` = [x0, y0, x1, y1] (a superset: the test decides).
    fn paint(&mut self, v: &View, bbox: [f64; 4], c: [u8; 3], inside: impl Fn(f64, f64) -> bool) {
        let (w, h) = (self.width as f64, self.height as f64);
        let col = |x: f64| ((x - v.x0) / (v.x1 - v.x0) * w).clamp(0.0, w);
        let row = |y: f64| ((v.y1 - y) / (v.y1 - v.y0) * h).clamp(0.0, h);
        let (c0, c1) = (col(bbox[0]).floor() as usize, col(bbox[2]).ceil() as usize);
        let (r0, r1) = (row(bbox[3]).floor() as usize, row(bbox[1]).ceil() as usize);
        for r in r0..r1.min(self.height) {
            for k in c0..c1.min(self.width) {
                let (x, y) = self.centre(v, k, r);
                if inside(x, y) {
                    let i = (r * self.width + k) * 3;
                    self.rgb[i..i + 3].copy_from_slice(&c);
                }
            }
        }
    }

    /// An axis-aligned box [x0, x1] × [y0, y1] in world coordinates.
    pub fn fill_rect(&mut self, v: &View, r: [f64; 4], c: [u8; 3]) {
        let [x0, y0, x1, y1] = r;
        self.paint(v, r, c, |x, y| x >= x0 && x <= x1 && y >= y0 && y <= y1);
    }

    /// A disc; its radius is at least `min_px` pixels so small bodies stay visible.
    pub fn fill_disc(&mut self, v: &View, cx: f64, cy: f64, radius: f64, min_px: f64, c: [u8; 3]) {
        let px = (v.x1 - v.x0) / self.width as f64;
        let r = radius.max(min_px * px);
        if !(cx.is_finite() && cy.is_finite()) {
            return;
        }
        let bbox = [cx - r, cy - r, cx + r, cy + r];
        self.paint(v, bbox, c, |x, y| {
            (x - cx).powi(2) + (y - cy).powi(2) <= r * r
        });
    }

    /// Binary PPM (P6): viewable anywhere, no encoder needed.
    pub fn to_ppm(&self) -> Vec<u8> {
        let mut out = format!("P6\n{} {}\n255\n", self.width, self.height).into_bytes();
        out.extend_from_slice(&self.rgb);
        out
    }
}

/// Colours shared by the tasks.
pub mod palette {
    pub const FLOOR: [u8; 3] = [235, 235, 225];
    pub const WALL: [u8; 3] = [70, 70, 80];
    pub const AGENT: [u8; 3] = [220, 40, 30];
    /// A lit burner's flame (the tabletop's stove).
    pub const FLAME: [u8; 3] = [250, 150, 20];
    pub const GOAL: [u8; 3] = [40, 170, 60];
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Painting only the shape's pixel box gives exactly the pixels a full scan gives.
    #[test]
    fn bounding_boxes_lose_no_pixel() {
        let v = View {
            x0: 0.0,
            y0: 0.0,
            x1: 3.6,
            y1: 3.6,
        };
        let mut rng = crate::rng::Rng::new(5);
        for _ in 0..200 {
            let (cx, cy, r) = (
                rng.uniform(-0.5, 4.0),
                rng.uniform(-0.5, 4.0),
                rng.uniform(0.0, 1.0),
            );
            let mut a = Image::observation();
            a.fill_disc(&v, cx, cy, r, 0.0, [1, 2, 3]);
            let rect = [cx - r, cy - r, cx + r * 0.7, cy + r * 1.3];
            a.fill_rect(&v, rect, [4, 5, 6]);
            let mut b = Image::observation();
            for row in 0..SIZE {
                for col in 0..SIZE {
                    let (x, y) = b.centre(&v, col, row);
                    let i = (row * SIZE + col) * 3;
                    if (x - cx).powi(2) + (y - cy).powi(2) <= r * r {
                        b.rgb[i..i + 3].copy_from_slice(&[1, 2, 3]);
                    }
                    if x >= rect[0] && x <= rect[2] && y >= rect[1] && y <= rect[3] {
                        b.rgb[i..i + 3].copy_from_slice(&[4, 5, 6]);
                    }
                }
            }
            assert!(a == b);
        }
    }
}
