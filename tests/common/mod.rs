//! Helpers shared by the integration tests (`mod common;` in each file that uses them).

/// A child process killed (and reaped) when the test ends early, so that a failing test
/// leaves no long run behind.
pub struct Guard(pub Option<std::process::Child>);

impl Guard {
    pub fn id(&self) -> u32 {
        self.0.as_ref().unwrap().id()
    }
    pub fn take(mut self) -> std::process::Child {
        self.0.take().unwrap()
    }
}

impl Drop for Guard {
    fn drop(&mut self) {
        if let Some(c) = self.0.as_mut() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}
