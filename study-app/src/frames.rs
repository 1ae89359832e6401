//! Decoded frames between a clip's decoder and the screen: what a clip is ([`ClipInfo`]), a
//! decoded picture ([`Frame`]), the bounded queue a decoder worker fills ([`FrameQueue`]),
//! the stream that owns the worker ([`ClipStream`]) and which frame is due when
//! ([`frame_due`]). The decoders themselves are [`crate::clip`] (MP4) and
//! [`crate::sequence`] (image sequences); [`crate::stream`] picks one.

use std::collections::VecDeque;
use std::sync::{Arc, Condvar, Mutex, MutexGuard};

/// The largest clip side: 4K UHD (3840 × 2160) fits; a decoded frame beyond it would no longer
/// be a stimulus on a lab screen but a memory problem.
pub const MAX_CLIP_SIDE: u32 = 4096;

/// How far ahead of the screen the decoder may run.
pub const QUEUE_SECONDS: f64 = 0.25;
/// The most bytes of decoded frames the queue holds, whatever the frame rate (but never fewer
/// than 2 frames: a 4,096 × 4,096 clip queues 2 frames of 64 MiB).
pub const QUEUE_MAX_BYTES: usize = 64 << 20;

/// What a clip is, read from its container (and its first picture) without decoding it whole.
#[derive(Debug, Clone, PartialEq)]
pub struct ClipInfo {
    /// `H.264 High 4:2:0 8-bit`, from the sequence parameter set.
    pub codec: String,
    pub width: u32,
    pub height: u32,
    pub fps: f64,
    /// Video samples in the track (one picture each).
    pub frames: u32,
    pub duration_s: f64,
    /// The file also has an audio track (ignored: studies are silent).
    pub has_audio: bool,
}

impl ClipInfo {
    /// Frames the queue may hold for this clip: [`QUEUE_SECONDS`] of it, no more than
    /// [`QUEUE_MAX_BYTES`] of RGBA, and at least 2.
    pub fn queue_frames(&self) -> usize {
        let frame_bytes = (self.width as usize * self.height as usize * 4).max(1);
        // (less a hair: 24.000001 fps from a container's rounded duration is still 6 frames)
        let by_time = (self.fps * QUEUE_SECONDS - 1e-6).ceil() as usize;
        by_time.min(QUEUE_MAX_BYTES / frame_bytes).max(2)
    }
}

/// One decoded picture. `index` counts presented frames from the clip's start; a looping clip
/// goes on counting, so frame `k` of a looping clip shows picture `k mod frames`.
#[derive(Debug, Clone)]
pub struct Frame {
    pub index: u64,
    pub width: u32,
    pub height: u32,
    pub rgba: Vec<u8>,
}

/// A bounded single-producer queue of decoded frames. `push` blocks while it is full, so the
/// decoder never runs more than `capacity` frames ahead; it records the most frames it ever
/// held. Hand-written rather than `std::sync::mpsc::sync_channel` because the consumer must
/// look at the next frame's index without taking it, and a test must see the high-water mark.
#[derive(Debug)]
pub struct FrameQueue {
    capacity: usize,
    state: Mutex<QueueState>,
    space: Condvar,
}

#[derive(Debug, Default)]
struct QueueState {
    frames: VecDeque<Frame>,
    high_water: usize,
    /// The consumer is gone: the producer stops at its next push.
    closed: bool,
    /// The producer is done: `Ok` at the clip's end, `Err` with why decoding stopped.
    finished: Option<Result<(), String>>,
}

impl FrameQueue {
    pub fn new(capacity: usize) -> Self {
        FrameQueue {
            capacity: capacity.max(1),
            state: Mutex::new(QueueState::default()),
            space: Condvar::new(),
        }
    }

    fn lock(&self) -> MutexGuard<'_, QueueState> {
        // A panicking holder cannot leave the deque half-updated (push_back/pop_front are
        // atomic with respect to it), so a poisoned lock is still usable.
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Adds a frame, waiting while the queue is full. `false`: the consumer closed the queue.
    pub fn push(&self, frame: Frame) -> bool {
        let mut state = self.lock();
        while state.frames.len() >= self.capacity && !state.closed {
            state = self.space.wait(state).unwrap_or_else(|e| e.into_inner());
        }
        if state.closed {
            return false;
        }
        state.frames.push_back(frame);
        state.high_water = state.high_water.max(state.frames.len());
        true
    }

    /// The index of the next frame, if one is decoded.
    pub fn next_index(&self) -> Option<u64> {
        self.lock().frames.front().map(|f| f.index)
    }

    /// Takes the next frame, if one is decoded (never waits).
    pub fn pop(&self) -> Option<Frame> {
        let frame = self.lock().frames.pop_front();
        if frame.is_some() {
            self.space.notify_one();
        }
        frame
    }

    pub fn len(&self) -> usize {
        self.lock().frames.len()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// The most frames the queue has held at once.
    pub fn high_water(&self) -> usize {
        self.lock().high_water
    }

    /// The consumer is done: a waiting or later push returns `false`.
    pub fn close(&self) {
        self.lock().closed = true;
        self.space.notify_all();
    }

    /// The producer is done (at the clip's end, or with the reason it stopped).
    pub fn finish(&self, outcome: Result<(), String>) {
        self.lock().finished = Some(outcome);
    }

    /// `Some(Ok)` once the whole clip is decoded, `Some(Err)` if decoding failed.
    pub fn finished(&self) -> Option<Result<(), String>> {
        self.lock().finished.clone()
    }
}

/// A clip being decoded on a worker thread into a bounded queue. Dropping it closes the queue,
/// which ends the thread at its next frame.
#[derive(Debug)]
pub struct ClipStream {
    pub info: ClipInfo,
    queue: Arc<FrameQueue>,
}

impl ClipStream {
    /// Starts `worker` on its own thread, decoding into a queue sized for `info` (the
    /// clip's kind picks the worker: [`crate::stream::start`]). The queue is closed when the
    /// stream drops, which ends the worker at its next frame.
    pub fn spawn(
        info: ClipInfo,
        worker: impl FnOnce(&FrameQueue) -> Result<(), String> + Send + 'static,
    ) -> Result<ClipStream, String> {
        let queue = Arc::new(FrameQueue::new(info.queue_frames()));
        let producer = Arc::clone(&queue);
        std::thread::Builder::new()
            .name("clip decoder".into())
            .spawn(move || {
                let outcome = worker(&producer);
                producer.finish(outcome);
            })
            .map_err(|e| format!("cannot start the clip decoder: {e}"))?;
        Ok(ClipStream { info, queue })
    }

    pub fn queue(&self) -> &FrameQueue {
        &self.queue
    }

    /// The newest decoded frame whose index is at most `due`, dropping older ones (they were
    /// due earlier and are no longer shown). `None` when no such frame is decoded yet.
    pub fn take_due(&self, due: u64) -> Option<Frame> {
        let mut latest = None;
        while self.queue.next_index().is_some_and(|k| k <= due) {
            latest = self.queue.pop();
        }
        latest
    }
}

impl Drop for ClipStream {
    fn drop(&mut self) {
        self.queue.close();
    }
}

/// Which frame of a clip playing since `onset_s` is due at `now_s`: counted on without end for a
/// looping clip, held on the last frame otherwise.
pub fn frame_due(frames: u32, fps: f64, looping: bool, onset_s: f64, now_s: f64) -> u64 {
    let elapsed = (now_s - onset_s).max(0.0);
    let k = (elapsed * fps).floor() as u64;
    if looping {
        k
    } else {
        k.min(u64::from(frames.saturating_sub(1)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_are_due_at_the_clip_rate_and_held_at_the_end_unless_looping() {
        assert_eq!(frame_due(84, 24.0, false, 10.0, 10.0), 0);
        assert_eq!(
            frame_due(84, 24.0, false, 10.0, 10.0 + 1.0 / 24.0 + 1e-9),
            1
        );
        assert_eq!(frame_due(84, 24.0, false, 10.0, 13.4), 81);
        assert_eq!(frame_due(84, 24.0, false, 10.0, 99.0), 83);
        assert_eq!(frame_due(84, 24.0, false, 10.0, 9.0), 0);
        assert_eq!(frame_due(84, 24.0, true, 10.0, 14.0), 96);
    }

    #[test]
    fn the_due_frame_is_the_newest_decoded_one_and_older_ones_are_dropped() {
        let queue = FrameQueue::new(4);
        for index in 0..4 {
            assert!(queue.push(Frame {
                index,
                width: 1,
                height: 1,
                rgba: vec![index as u8; 4],
            }));
        }
        let stream = ClipStream {
            info: ClipInfo {
                codec: String::new(),
                width: 1,
                height: 1,
                fps: 24.0,
                frames: 4,
                duration_s: 4.0 / 24.0,
                has_audio: false,
            },
            queue: Arc::new(queue),
        };
        assert_eq!(stream.take_due(2).map(|f| f.index), Some(2));
        assert!(stream.take_due(2).is_none(), "frame 3 is not due yet");
        assert_eq!(stream.take_due(9).map(|f| f.index), Some(3));
        drop(stream); // closes the queue
    }

    #[test]
    fn a_closed_queue_refuses_frames() {
        let queue = FrameQueue::new(1);
        queue.close();
        assert!(!queue.push(Frame {
            index: 0,
            width: 1,
            height: 1,
            rgba: vec![],
        }));
    }
}
